//! The catalogue by natural keys (`fgmcal catalogue dump`), for comparing two
//! catalogues: no row ids, no run ids, no mtimes.

use super::{Catalogue, CatalogueError, Dump};

impl Catalogue {
    /// The whole catalogue by natural keys, for comparing two catalogues.
    pub fn dump(&self) -> Result<Dump, CatalogueError> {
        let products = self.products()?;
        let tables = self.tables()?;
        let c = self.lock();
        let all = |q: &str| -> Result<Vec<(String, String, String)>, CatalogueError> {
            let mut st = c.prepare(q).map_err(|e| self.sql(e))?;
            let rows = st
                .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
                .map_err(|e| self.sql(e))?;
            rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
        };
        let mut edges = all(
            "SELECT 'input', p.path, i.root || ':' || i.path || '@' || i.sha256 FROM edges e
               JOIN products p ON e.kind='input' AND p.id=e.src JOIN inputs i ON i.id=e.dst
             UNION ALL SELECT 'table', p.path, t.path || '@' || t.sha256 FROM edges e
               JOIN products p ON e.kind='table' AND p.id=e.src JOIN tables t ON t.id=e.dst
             UNION ALL SELECT 'parent', t.path || '@' || t.sha256, i.root || ':' || i.path || '@' || i.sha256 FROM edges e
               JOIN tables t ON e.kind='parent' AND t.id=e.src JOIN inputs i ON i.id=e.dst",
        )?;
        edges.sort();
        let mut st = c
            .prepare("SELECT root, path, sha256, size, data_version FROM inputs ORDER BY root, path, sha256")
            .map_err(|e| self.sql(e))?;
        let inputs = st
            .query_map([], super::input_row)
            .map_err(|e| self.sql(e))?
            .collect::<Result<_, _>>()
            .map_err(|e| self.sql(e))?;
        let products = products
            .into_iter()
            .map(|(mut p, r)| {
                p.id = 0;
                (p, r)
            })
            .collect();
        let tables = tables
            .into_iter()
            .map(|mut t| {
                t.id = 0;
                t
            })
            .collect();
        Ok(Dump {
            products,
            inputs,
            tables,
            edges,
        })
    }
}
