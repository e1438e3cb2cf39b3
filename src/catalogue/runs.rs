//! What the run report asks of the catalogue: which runs wrote which products, and
//! the tables of every product, each in one query.

use super::{Catalogue, CatalogueError, TableRow};

impl Catalogue {
    /// The runs started at or after `started` (UTC, the runs table's format), oldest
    /// first: a reprocess and its worker processes each open one.
    pub fn runs_since(&self, started: &str) -> Result<Vec<i64>, CatalogueError> {
        let c = self.lock();
        let mut st = c
            .prepare("SELECT id FROM runs WHERE started >= ?1 ORDER BY id")
            .map_err(|e| self.sql(e))?;
        let rows = st
            .query_map([started], |r| r.get::<_, i64>(0))
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }

    /// The newest run's id and start (UTC), if any.
    pub fn last_run(&self) -> Result<Option<(i64, String)>, CatalogueError> {
        use rusqlite::OptionalExtension;
        let c = self.lock();
        c.query_row(
            "SELECT id, started FROM runs ORDER BY id DESC LIMIT 1",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .optional()
        .map_err(|e| self.sql(e))
    }

    /// Every product's path and the run that registered it (None: found by a
    /// reconciliation or a rebuild).
    pub fn product_runs(&self) -> Result<Vec<(String, Option<i64>)>, CatalogueError> {
        let c = self.lock();
        let mut st = c
            .prepare("SELECT path, run FROM products ORDER BY path")
            .map_err(|e| self.sql(e))?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }

    /// (product path, table) for every table edge.
    pub fn product_tables(&self) -> Result<Vec<(String, TableRow)>, CatalogueError> {
        let c = self.lock();
        let mut st = c
            .prepare(
                "SELECT p.path, t.id, t.table_id, t.version, t.kind, t.path, t.sha256, t.present
                 FROM products p JOIN edges e ON e.kind='table' AND e.src=p.id
                 JOIN tables t ON t.id=e.dst ORDER BY p.path, t.path",
            )
            .map_err(|e| self.sql(e))?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, TableRow::from_row(r, 1)?)))
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }
}
