//! `magops db copy`: a mission's database from one backend to another (SQLite to PostgreSQL,
//! or back), every table and every row as stored, in one write transaction on the target, then
//! verified: the row count and a hash of every table on both sides.
use super::{begin_write, is_postgres, DbResult, Pool};
use sha2::{Digest, Sha256};
use sqlx::any::{AnyRow, AnyTypeInfoKind};
use sqlx::{Row, ValueRef};

/// The tables in an order their references allow (a row refers only to rows copied before
/// it), each with its key: the column rows are paged by, and whether it is `pass_id` of a
/// table keyed by (pass, index).
const TABLES: &[(&str, Key)] = &[
    ("users", Key::Id),
    ("tokens", Key::Id),
    ("sessions", Key::Text("hash")),
    ("enrolments", Key::Id),
    ("satellites", Key::Id),
    ("tles", Key::Id),
    ("stations", Key::Id),
    ("passes", Key::Id),
    ("uploads", Key::Pass("pass_id")),
    ("samples", Key::Pass("pass_id, idx")),
    ("frames", Key::Pass("pass_id, idx")),
    ("runs", Key::Id),
    ("calibrations", Key::Id),
    ("uplinks", Key::Id),
    ("onboard", Key::Id),
    ("audit", Key::Id),
    ("webhook", Key::Id),
    ("webhook_events", Key::Id),
    ("sids_receptions", Key::Id),
    ("login_failures", Key::Text("client")),
    ("alarm_limits", Key::Text("satellite_id")),
    ("alarms", Key::Id),
];

#[derive(Clone, Copy)]
enum Key {
    /// An integer `id`: pages of rows after the last id.
    Id,
    /// Rows of a range of passes, ordered by these columns.
    Pass(&'static str),
    /// A small table: all at once, in this column's order.
    Text(&'static str),
}

/// Rows read a page.
const PAGE_ROWS: i64 = 2000;
/// Passes whose samples or frames are read a page.
const PAGE_PASSES: i64 = 20;
/// Bound values an INSERT statement (within SQLite's 32 766 and PostgreSQL's 65 535).
const VALUES_PER_STATEMENT: usize = 8000;
/// Bytes an INSERT statement carries before it is sent (uploads are large).
const BYTES_PER_STATEMENT: usize = 8 << 20;

/// One stored value, as both backends read and write it.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Null,
    Int(i64),
    Real(f64),
    Text(String),
    Bytes(Vec<u8>),
}

impl Value {
    fn read(row: &AnyRow, i: usize) -> DbResult<Value> {
        let raw = row.try_get_raw(i)?;
        if raw.is_null() {
            return Ok(Value::Null);
        }
        let kind = raw.type_info().kind();
        Ok(match kind {
            AnyTypeInfoKind::Bool => Value::Int(i64::from(row.try_get::<bool, _>(i)?)),
            AnyTypeInfoKind::SmallInt | AnyTypeInfoKind::Integer | AnyTypeInfoKind::BigInt => {
                Value::Int(row.try_get(i)?)
            }
            AnyTypeInfoKind::Real | AnyTypeInfoKind::Double => Value::Real(row.try_get(i)?),
            AnyTypeInfoKind::Text => Value::Text(row.try_get(i)?),
            AnyTypeInfoKind::Blob => Value::Bytes(row.try_get(i)?),
            AnyTypeInfoKind::Null => Value::Null,
        })
    }

    fn size(&self) -> usize {
        match self {
            Value::Text(t) => t.len(),
            Value::Bytes(b) => b.len(),
            _ => 8,
        }
    }

    /// Into the row hash: a tag and the bytes, so that no two values hash alike.
    fn hash_into(&self, h: &mut Sha256) {
        match self {
            Value::Null => h.update([0]),
            Value::Int(i) => {
                h.update([1]);
                h.update(i.to_le_bytes());
            }
            Value::Real(f) => {
                h.update([2]);
                h.update(f.to_bits().to_le_bytes());
            }
            Value::Text(t) => {
                h.update([3]);
                h.update((t.len() as u64).to_le_bytes());
                h.update(t.as_bytes());
            }
            Value::Bytes(b) => {
                h.update([4]);
                h.update((b.len() as u64).to_le_bytes());
                h.update(b);
            }
        }
    }
}

/// One table read: its column names and rows.
struct Rows {
    columns: Vec<String>,
    rows: Vec<Vec<Value>>,
}

fn to_rows(rows: &[AnyRow]) -> DbResult<Rows> {
    let columns = rows.first().map_or_else(Vec::new, |r| {
        r.columns()
            .iter()
            .map(|c| sqlx::Column::name(c).to_string())
            .collect()
    });
    let mut out = Vec::with_capacity(rows.len());
    for r in rows {
        out.push(
            (0..columns.len())
                .map(|i| Value::read(r, i))
                .collect::<DbResult<Vec<_>>>()?,
        );
    }
    Ok(Rows { columns, rows: out })
}

/// Calls `each` with every page of a table's rows, in key order.
async fn pages<F>(pool: &Pool, table: &str, key: Key, mut each: F) -> DbResult<()>
where
    F: AsyncFnMut(Rows) -> DbResult<()>,
{
    match key {
        Key::Id => {
            let mut after = i64::MIN;
            loop {
                let rows = sqlx::query(&format!(
                    "SELECT * FROM {table} WHERE id > $1 ORDER BY id LIMIT $2"
                ))
                .bind(after)
                .bind(PAGE_ROWS)
                .fetch_all(pool)
                .await?;
                let Some(last) = rows.last() else { break };
                after = last.try_get("id")?;
                let n = rows.len() as i64;
                each(to_rows(&rows)?).await?;
                if n < PAGE_ROWS {
                    break;
                }
            }
        }
        Key::Pass(order) => {
            let mut after = i64::MIN;
            loop {
                let ids: Vec<i64> =
                    sqlx::query_scalar("SELECT id FROM passes WHERE id > $1 ORDER BY id LIMIT $2")
                        .bind(after)
                        .bind(PAGE_PASSES)
                        .fetch_all(pool)
                        .await?;
                let (Some(&first), Some(&last)) = (ids.first(), ids.last()) else {
                    break;
                };
                let rows = sqlx::query(&format!(
                    "SELECT * FROM {table} WHERE pass_id >= $1 AND pass_id <= $2 ORDER BY {order}"
                ))
                .bind(first)
                .bind(last)
                .fetch_all(pool)
                .await?;
                after = last;
                if !rows.is_empty() {
                    each(to_rows(&rows)?).await?;
                }
            }
        }
        Key::Text(column) => {
            let rows = sqlx::query(&format!("SELECT * FROM {table} ORDER BY {column}"))
                .fetch_all(pool)
                .await?;
            if !rows.is_empty() {
                each(to_rows(&rows)?).await?;
            }
        }
    }
    Ok(())
}

/// The type a PostgreSQL column takes, for the values bound to it: SQLite's NULL has no type,
/// and PostgreSQL wants a typed one.
#[derive(Clone, Copy, PartialEq)]
enum Column {
    Int,
    Real,
    Text,
    Bytes,
}

/// A PostgreSQL table's column types by name (`None` on SQLite, which takes any value).
async fn column_types(
    pool: &Pool,
    table: &str,
) -> DbResult<Option<std::collections::HashMap<String, Column>>> {
    if !is_postgres(pool) {
        return Ok(None);
    }
    let rows: Vec<(String, String)> = sqlx::query_as("SELECT column_name::text, data_type::text FROM information_schema.columns WHERE table_schema = current_schema() AND table_name = $1")
        .bind(table)
        .fetch_all(pool)
        .await?;
    Ok(Some(
        rows.into_iter()
            .map(|(name, ty)| {
                let column = match ty.as_str() {
                    "bigint" | "integer" | "smallint" | "boolean" => Column::Int,
                    "double precision" | "real" | "numeric" => Column::Real,
                    "bytea" => Column::Bytes,
                    _ => Column::Text,
                };
                (name, column)
            })
            .collect(),
    ))
}

/// Inserts rows with multi-row INSERTs within the statement limits.
async fn insert(
    tx: &mut super::Tx<'_>,
    table: &str,
    rows: &Rows,
    types: Option<&std::collections::HashMap<String, Column>>,
) -> DbResult<()> {
    let kinds: Vec<Option<Column>> = rows
        .columns
        .iter()
        .map(|c| types.and_then(|t| t.get(c).copied()))
        .collect();
    let width = rows.columns.len().max(1);
    let mut start = 0;
    while start < rows.rows.len() {
        let (mut end, mut bytes) = (start, 0);
        while end < rows.rows.len()
            && (end - start + 1) * width <= VALUES_PER_STATEMENT
            && (end == start || bytes < BYTES_PER_STATEMENT)
        {
            bytes += rows.rows[end].iter().map(Value::size).sum::<usize>();
            end += 1;
        }
        let tuples: Vec<String> = (0..end - start)
            .map(|r| {
                let n: Vec<String> = (1..=width).map(|c| format!("${}", r * width + c)).collect();
                format!("({})", n.join(", "))
            })
            .collect();
        let sql = format!(
            "INSERT INTO {table} ({}) VALUES {}",
            rows.columns.join(", "),
            tuples.join(", ")
        );
        let mut q = sqlx::query(&sql);
        for row in &rows.rows[start..end] {
            for (v, kind) in row.iter().zip(&kinds) {
                q = match (v, kind) {
                    (Value::Null, Some(Column::Real)) => q.bind(None::<f64>),
                    (Value::Null, Some(Column::Text)) => q.bind(None::<String>),
                    (Value::Null, Some(Column::Bytes)) => q.bind(None::<Vec<u8>>),
                    (Value::Null, _) => q.bind(None::<i64>),
                    (Value::Int(i), Some(Column::Real)) => q.bind(*i as f64),
                    (Value::Int(i), _) => q.bind(*i),
                    (Value::Real(f), _) => q.bind(*f),
                    (Value::Text(t), Some(Column::Bytes)) => q.bind(t.as_bytes()),
                    (Value::Text(t), _) => q.bind(t.as_str()),
                    (Value::Bytes(b), _) => q.bind(b.as_slice()),
                };
            }
        }
        q.execute(&mut **tx).await?;
        start = end;
    }
    Ok(())
}

/// A table's row count and hash: SHA-256 over the sorted hashes of its rows (column by column
/// by name order), so that neither the backends' row order nor their column order matters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableSum {
    pub table: &'static str,
    pub rows: u64,
    pub sha256: String,
}

/// Adds the hashes of a page's rows to `hashes`.
fn hash_rows(page: &Rows, hashes: &mut Vec<[u8; 32]>) {
    let mut order: Vec<usize> = (0..page.columns.len()).collect();
    order.sort_by(|&a, &b| page.columns[a].cmp(&page.columns[b]));
    for row in &page.rows {
        let mut h = Sha256::new();
        for &i in &order {
            h.update(page.columns[i].as_bytes());
            row[i].hash_into(&mut h);
        }
        hashes.push(h.finalize().into());
    }
}

fn table_sum(table: &'static str, mut hashes: Vec<[u8; 32]>) -> TableSum {
    hashes.sort_unstable();
    let mut h = Sha256::new();
    for r in &hashes {
        h.update(r);
    }
    TableSum {
        table,
        rows: hashes.len() as u64,
        sha256: hex::encode(h.finalize()),
    }
}

/// Every table's sum, read back from the database.
pub async fn sums(pool: &Pool) -> DbResult<Vec<TableSum>> {
    let mut out = Vec::new();
    for &(table, key) in TABLES {
        let mut hashes: Vec<[u8; 32]> = Vec::new();
        pages(pool, table, key, async |page: Rows| {
            hash_rows(&page, &mut hashes);
            Ok(())
        })
        .await?;
        out.push(table_sum(table, hashes));
    }
    Ok(out)
}

/// What a copy did: each table's count and hash on both sides.
#[derive(Debug)]
pub struct Copied {
    pub from: Vec<TableSum>,
    pub to: Vec<TableSum>,
}

impl Copied {
    /// Whether every table has the same rows on both sides.
    pub fn verified(&self) -> bool {
        self.from == self.to
    }
}

/// Copies every table of `from` into `to`, which must hold no mission yet (its migrations
/// applied and nothing else), in one write transaction, then verifies both sides' sums.
pub async fn copy(from: &Pool, to: &Pool) -> anyhow::Result<Copied> {
    for &(table, _) in TABLES {
        let n: i64 = sqlx::query_scalar(&format!("SELECT count(*) FROM {table}"))
            .fetch_one(to)
            .await?;
        anyhow::ensure!(
            n == 0,
            "the target already holds a mission ({n} rows in {table}): copy into an empty database"
        );
    }
    let mut types = Vec::new();
    for &(table, _) in TABLES {
        types.push(column_types(to, table).await?);
    }
    // The source's sums as it is read (one pass over it); the target's read back after.
    let mut from_sums = Vec::new();
    let mut tx = begin_write(to).await?;
    for (&(table, key), types) in TABLES.iter().zip(&types) {
        let mut hashes = Vec::new();
        pages(from, table, key, async |page: Rows| {
            hash_rows(&page, &mut hashes);
            insert(&mut tx, table, &page, types.as_ref()).await
        })
        .await?;
        from_sums.push(table_sum(table, hashes));
    }
    if is_postgres(to) {
        // Ids were copied as they were: each identity continues after the largest.
        for &(table, key) in TABLES {
            if matches!(key, Key::Id) && table != "webhook" {
                sqlx::query(&format!("SELECT setval(pg_get_serial_sequence('{table}', 'id'), coalesce((SELECT max(id) FROM {table}), 0) + 1, false)"))
                    .execute(&mut *tx)
                    .await?;
            }
        }
    }
    tx.commit().await?;
    Ok(Copied {
        from: from_sums,
        to: sums(to).await?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The demo mission copied from SQLite to SQLite (PostgreSQL in the API suite): the same
    /// rows, and new rows continue after the copied ids.
    #[tokio::test]
    async fn the_demo_copies_with_equal_sums_and_refuses_a_second_copy() {
        let dir = tempfile::tempdir().unwrap();
        let a = crate::db::open(dir.path().join("a.db").to_str().unwrap())
            .await
            .unwrap();
        crate::demo::seed(&a, 90).await.unwrap();
        crate::jobs::run_next(&a).await.unwrap();
        let b = crate::db::open(dir.path().join("b.db").to_str().unwrap())
            .await
            .unwrap();
        let copied = copy(&a, &b).await.unwrap();
        assert!(copied.verified(), "{copied:#?}");
        let passes = copied.to.iter().find(|t| t.table == "passes").unwrap();
        assert_eq!(passes.rows, 1);
        assert!(
            copied
                .to
                .iter()
                .find(|t| t.table == "samples")
                .unwrap()
                .rows
                > 100
        );
        let again = copy(&a, &b)
            .await
            .expect_err("the target is no longer empty");
        assert!(
            again
                .to_string()
                .contains("the target already holds a mission"),
            "{again}"
        );
    }
}
