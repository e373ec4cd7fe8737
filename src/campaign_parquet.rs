//! `episodes.parquet`: a campaign's rows in one row group, written with the `parquet` crate's
//! column writer (no Arrow: its dozen crates would double the build for one table).

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use parquet::basic::Compression;
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;

use crate::campaign::{COLUMNS, Cell, Kind, Row};

/// The Parquet schema of [`COLUMNS`]: strings UTF-8, `failure` optional (null on success).
pub fn schema() -> String {
    let mut s = String::from("message episodes {\n");
    for (name, kind) in COLUMNS {
        s += &match kind {
            Kind::F64 => format!("  required double {name};\n"),
            Kind::I64 => format!("  required int64 {name};\n"),
            Kind::Bool => format!("  required boolean {name};\n"),
            Kind::Str => format!("  required binary {name} (UTF8);\n"),
            Kind::OptStr => format!("  optional binary {name} (UTF8);\n"),
        };
    }
    s + "}\n"
}

/// Write `rows` to `path`.
///
/// # Errors
/// If the file cannot be written.
pub fn write_parquet(path: &Path, rows: &[Row]) -> Result<()> {
    let schema = Arc::new(parse_message_type(&schema()).context("the episodes schema")?);
    let props = Arc::new(WriterProperties::builder().set_compression(Compression::SNAPPY).set_created_by("parcel-lift campaign".into()).build());
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut writer = SerializedFileWriter::new(file, schema, props)?;
    let cells: Vec<Vec<Cell>> = rows.iter().map(Row::cells).collect();
    let mut group = writer.next_row_group()?;
    let mut k = 0;
    while let Some(mut column) = group.next_column()? {
        let col = cells.iter().map(|r| &r[k]);
        match COLUMNS[k].1 {
            Kind::F64 => {
                let v: Vec<f64> = col.map(|c| if let Cell::F64(x) = c { *x } else { unreachable!("column {k} is f64") }).collect();
                column.typed::<DoubleType>().write_batch(&v, None, None)?;
            }
            Kind::I64 => {
                let v: Vec<i64> = col.map(|c| if let Cell::I64(x) = c { *x } else { unreachable!("column {k} is i64") }).collect();
                column.typed::<Int64Type>().write_batch(&v, None, None)?;
            }
            Kind::Bool => {
                let v: Vec<bool> = col.map(|c| if let Cell::Bool(x) = c { *x } else { unreachable!("column {k} is bool") }).collect();
                column.typed::<BoolType>().write_batch(&v, None, None)?;
            }
            Kind::Str => {
                let v: Vec<ByteArray> = col.map(|c| if let Cell::Str(x) = c { ByteArray::from(*x) } else { unreachable!("column {k} is str") }).collect();
                column.typed::<ByteArrayType>().write_batch(&v, None, None)?;
            }
            Kind::OptStr => {
                let opt: Vec<Option<&str>> = col.map(|c| if let Cell::OptStr(x) = c { x.as_deref() } else { unreachable!("column {k} is opt str") }).collect();
                let def: Vec<i16> = opt.iter().map(|o| i16::from(o.is_some())).collect();
                let v: Vec<ByteArray> = opt.iter().flatten().map(|s| ByteArray::from(*s)).collect();
                column.typed::<ByteArrayType>().write_batch(&v, Some(&def), None)?;
            }
        }
        column.close()?;
        k += 1;
    }
    group.close()?;
    writer.close()?;
    Ok(())
}
