"""The 12-parameter sensor model and the despin, written from the L1 contract (§3, §4)
with NumPy alone, as an independent reference for fgmcal's calibration
(tests/it/calibrate/truth.rs).

Usage: sensor_model.py IN.json OUT.json

IN.json: {"prior_csv": text of a prior calibration (contract §4),
          "sensor1_azimuth_deg": alpha,
          "sun_epoch": [ns, ...],
          "samples": [{"t": ns, "range": 0|1, "b_123": [b1, b2, b3]}, ...]}
OUT.json: {"matrix": {"low": M, "high": M},
           "samples": [{"b_omb": [...], "b_dmpa": [...]}, ...]}
"""

import json
import sys

import numpy as np

COLUMNS = ["G1", "G2", "G3", "dTheta1", "dTheta2", "dPhi1", "dPhi2", "U3a", "U3b", "O1", "O2", "O3"]


def parse_prior(text):
    """Rows of the prior CSV by range name: list of (valid_from_utc, {column: value})."""
    lines = [l for l in text.splitlines() if l.strip() and not l.startswith("#")]
    head = lines[0].split(",")
    rows = {}
    for line in lines[1:]:
        cells = dict(zip(head, line.split(",")))
        rows.setdefault(cells["range"], []).append(
            (cells["valid_from_utc"], {c: float(cells[c]) for c in COLUMNS})
        )
    return rows


def sensor_matrix(p):
    """M of contract §3: b_123 = M·B_OMB + O. Angles in degrees."""

    def row(g, theta_deg, phi_deg):
        th, ph = np.radians(theta_deg), np.radians(phi_deg)
        return g * np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])

    r1 = row(p["G1"], 90.0 - p["dTheta1"], p["dPhi1"])
    r2 = row(p["G2"], 90.0 - p["dTheta2"], 90.0 + p["dPhi2"])
    a, b = p["U3a"], p["U3b"]
    r3 = p["G3"] * np.array([a, b, np.sqrt(1.0 - a * a - b * b)])
    return np.vstack([r1, r2, r3])


def spin_phase(sun, t):
    """phi(t): linear from 0 to 2*pi between consecutive sun pulses t_k <= t < t_k+1."""
    k = int(np.searchsorted(sun, t, side="right")) - 1
    if k < 0 or k + 1 >= len(sun):
        return None
    return 2.0 * np.pi * (t - sun[k]) / (sun[k + 1] - sun[k])


def omb_to_dmpa(b_omb, psi):
    """Inverts B_OMB,x = cos psi Bx + sin psi By, B_OMB,y = -sin psi Bx + cos psi By."""
    rot = np.array(
        [[np.cos(psi), np.sin(psi), 0.0], [-np.sin(psi), np.cos(psi), 0.0], [0.0, 0.0, 1.0]]
    )
    return np.linalg.solve(rot, b_omb)


def main():
    inp = json.load(open(sys.argv[1]))
    prior = parse_prior(inp["prior_csv"])
    # One row per range in these inputs (a row applies until the next of its range).
    params = {}
    for name, code in (("low", 0), ("high", 1)):
        (only,) = prior[name]
        params[code] = only[1]
    alpha = np.radians(inp["sensor1_azimuth_deg"])
    sun = np.array(inp["sun_epoch"], dtype=np.int64)
    out = {"matrix": {n: sensor_matrix(params[c]).tolist() for n, c in (("low", 0), ("high", 1))}}
    samples = []
    for s in inp["samples"]:
        p = params[s["range"]]
        m = sensor_matrix(p)
        o = np.array([p["O1"], p["O2"], p["O3"]])
        b_omb = np.linalg.solve(m, np.array(s["b_123"], dtype=np.float64) - o)
        phi = spin_phase(sun, s["t"])
        b_dmpa = None if phi is None else omb_to_dmpa(b_omb, phi + alpha).tolist()
        samples.append({"b_omb": b_omb.tolist(), "b_dmpa": b_dmpa})
    out["samples"] = samples
    json.dump(out, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
