//! TOML configuration files for `pipeline::Config`: any subset of the keys, the
//! rest at their defaults; unknown keys and wrong types are errors naming the
//! file, the key and the fix. The keys' documentation is [`keys::KEYS`].

pub mod keys;

use crate::pipeline::Config;
use keys::{KeyDoc, KEYS};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: cannot read the configuration file: {source} (fix: check the path given to --config)", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not valid TOML: {detail} (fix: see `fgmcal config --print-defaults` for the layout)", path.display())]
    Syntax { path: PathBuf, detail: String },
    #[error("{}: unknown key `{key}`{hint} (fix: remove it or correct its spelling; `fgmcal config --print-defaults` lists every key)", path.display())]
    UnknownKey {
        path: PathBuf,
        key: String,
        hint: String,
    },
    #[error("{}: key `{key}` {detail} (fix: give {unit}; `fgmcal config --print-defaults` shows its default)", path.display())]
    BadValue {
        path: PathBuf,
        key: String,
        detail: String,
        unit: String,
    },
}

/// The documentation of a dotted key, if any.
pub fn doc(key: &str) -> Option<&'static KeyDoc> {
    KEYS.iter().find(|k| k.key == key)
}

/// Every leaf key of `Config` (dotted), from its serialised default: struct fields
/// are objects, everything else (numbers, strings, lists, enums, unset options) a leaf.
pub fn config_keys() -> Vec<String> {
    fn walk(v: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(x, &p, out);
                }
            }
            _ => out.push(prefix.to_string()),
        }
    }
    let mut out = Vec::new();
    if let Ok(v) = serde_json::to_value(Config::default()) {
        walk(&v, "", &mut out);
    }
    out
}

fn defaults_toml_value() -> toml::Table {
    // Config is plain data; a field TOML cannot hold would show in the round-trip
    // test, and here as errors naming the keys it leaves out.
    toml::Table::try_from(Config::default()).unwrap_or_default()
}

fn lookup<'a>(t: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let first = parts.next()?;
    let mut v = t.get(first)?;
    for p in parts {
        v = v.as_table()?.get(p)?;
    }
    Some(v)
}

/// A TOML file with every key at its default, each with its unit and meaning.
pub fn defaults_toml() -> String {
    let t = defaults_toml_value();
    let mut s = String::from(
        "# fgmcal configuration: every parameter at its default.\n\
         # Give a file with any subset of these keys to --config; keys left out keep\n\
         # their default. Products record every parameter, so changing one makes\n\
         # `fgmcal reprocess` remake what depends on it.\n",
    );
    let mut section = "";
    for d in KEYS {
        let (table, leaf) = d.key.rsplit_once('.').unwrap_or(("", d.key));
        if table != section {
            s.push_str(&format!("\n[{table}]\n"));
            section = table;
        }
        s.push_str(&format!("# {} [{}]\n", d.doc, d.unit));
        match lookup(&t, d.key) {
            Some(v) => s.push_str(&format!("{leaf} = {v}\n")),
            None => s.push_str(&format!("# {leaf} =   (unset by default)\n")),
        }
    }
    s
}

/// Closest known key by edit distance, if close enough to be a misspelling.
fn suggest(key: &str, known: &[String]) -> Option<String> {
    fn lev(a: &str, b: &str) -> usize {
        let b: Vec<char> = b.chars().collect();
        let mut prev: Vec<usize> = (0..=b.len()).collect();
        for (i, ca) in a.chars().enumerate() {
            let mut cur = vec![i + 1; b.len() + 1];
            for (j, cb) in b.iter().enumerate() {
                cur[j + 1] = (prev[j] + usize::from(ca != *cb))
                    .min(prev[j + 1] + 1)
                    .min(cur[j] + 1);
            }
            prev = cur;
        }
        prev[b.len()]
    }
    let leaf = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    known
        .iter()
        .map(|k| (lev(key, k).min(lev(&leaf(key), &leaf(k)) + 1), k))
        .filter(|(d, _)| *d <= 3)
        .min_by_key(|(d, _)| *d)
        .map(|(_, k)| k.clone())
}

/// The dotted keys of a parsed file, each leaf with its value; a key that is no
/// key of `Config` is an error.
fn leaves(
    user: &toml::Table,
    defaults: &serde_json::Value,
    prefix: &str,
    path: &Path,
    known: &[String],
    out: &mut Vec<(String, toml::Value)>,
) -> Result<(), ConfigError> {
    for (k, v) in user {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        let Some(d) = defaults.get(k) else {
            let hint =
                suggest(&key, known).map_or(String::new(), |s| format!(" (did you mean `{s}`?)"));
            return Err(ConfigError::UnknownKey {
                path: path.to_path_buf(),
                key,
                hint,
            });
        };
        match (d, v) {
            (serde_json::Value::Object(_), toml::Value::Table(t)) => {
                leaves(t, d, &key, path, known, out)?
            }
            (serde_json::Value::Object(_), _) => {
                return Err(ConfigError::BadValue {
                    path: path.to_path_buf(),
                    detail: format!("is a table of keys, not a value (`[{key}]` holds them)"),
                    key,
                    unit: "a table".into(),
                })
            }
            _ => out.push((key, v.clone())),
        }
    }
    Ok(())
}

fn set(t: &mut toml::Table, key: &str, v: toml::Value) {
    match key.split_once('.') {
        None => {
            t.insert(key.to_string(), v);
        }
        Some((head, rest)) => {
            let sub = t
                .entry(head.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if !sub.is_table() {
                *sub = toml::Value::Table(toml::Table::new());
            }
            if let toml::Value::Table(s) = sub {
                set(s, rest, v);
            }
        }
    }
}

/// Parse a configuration text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
    let user: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| ConfigError::Syntax {
            path: path.to_path_buf(),
            detail: e.to_string().trim_end().replace('\n', " "),
        })?;
    let defaults = serde_json::to_value(Config::default()).unwrap_or_default();
    let known = config_keys();
    let mut given = Vec::new();
    leaves(&user, &defaults, "", path, &known, &mut given)?;
    let base = defaults_toml_value();
    let build = |keys: &[(String, toml::Value)]| {
        let mut t = base.clone();
        for (k, v) in keys {
            set(&mut t, k, v.clone());
        }
        t.try_into::<Config>()
    };
    match build(&given) {
        Ok(c) => Ok(c),
        Err(_) => {
            // Name the first key whose value alone is wrong.
            for kv in &given {
                if let Err(e) = build(std::slice::from_ref(kv)) {
                    let unit = doc(&kv.0).map_or("a value of the default's type", |d| d.unit);
                    return Err(ConfigError::BadValue {
                        path: path.to_path_buf(),
                        key: kv.0.clone(),
                        detail: format!(
                            "= {}: {}",
                            kv.1,
                            e.to_string().trim_end().replace('\n', " ")
                        ),
                        unit: if unit == "-" {
                            "a value as in the key's comment".into()
                        } else {
                            format!("a value in {unit}")
                        },
                    });
                }
            }
            let e = build(&given)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            Err(ConfigError::BadValue {
                path: path.to_path_buf(),
                key: given.first().map(|g| g.0.clone()).unwrap_or_default(),
                detail: e,
                unit: "values of the defaults' types".into(),
            })
        }
    }
}

/// Read and parse a configuration file.
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        path: path.to_path_buf(),
        source: e,
    })?;
    parse(&text, path)
}
