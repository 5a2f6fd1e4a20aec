//! `swarmtrace export genome` (old name `genome export`): a genome (JSON file, or one row
//! of a `genomes.parquet`) as portable JSON or a Graphviz graph ([`crate::export::genome`]).

use crate::controller::genome::Genome;
use crate::export::genome::*;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// Output format of `export genome`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// Portable JSON: the genome, its named nodes and classified links.
    Json,
    /// Graphviz DOT of the network.
    Dot,
}

/// Arguments of `swarmtrace genome` (the old name of `export genome`, kept for one
/// release).
#[derive(Debug, clap::Args)]
pub struct GenomeArgs {
    /// The genome command.
    #[command(subcommand)]
    pub command: GenomeCommand,
}

/// The `genome` subcommands (old names).
#[derive(Debug, clap::Subcommand)]
pub enum GenomeCommand {
    /// Write a genome as portable JSON or as a Graphviz graph of its network.
    Export(ExportArgs),
}

/// Arguments of `swarmtrace export genome`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// A genome JSON file (e.g. gen-NNNN/champion.json), or a genomes.parquet with --id.
    pub file: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = ExportFormat::Json)]
    pub format: ExportFormat,
    /// The genome id to export from a genomes.parquet.
    #[arg(long)]
    pub id: Option<u32>,
    /// Draw disabled links (dotted) in the DOT graph.
    #[arg(long)]
    pub show_disabled: bool,
    /// Output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Reads genome `id` from a `genomes.parquet`.
fn genome_from_parquet(path: &Path, id: u32) -> Result<Genome> {
    use arrow_array::{Array, StringArray, UInt32Array};
    let f = crate::store::open_input(path).with_context(|| format!("{}", path.display()))?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .with_context(|| format!("{}: not a readable Parquet file", path.display()))?
        .build()?;
    for rb in reader {
        let rb = rb.with_context(|| format!("{}", path.display()))?;
        let ids = rb
            .column_by_name("genome_id")
            .and_then(|c| c.as_any().downcast_ref::<UInt32Array>())
            .with_context(|| {
                format!(
                    "{}: no uint32 column `genome_id` (not a genomes.parquet)",
                    path.display()
                )
            })?;
        let gs = rb
            .column_by_name("genome")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>())
            .with_context(|| {
                format!(
                    "{}: no string column `genome` (not a genomes.parquet)",
                    path.display()
                )
            })?;
        for i in 0..ids.len() {
            if ids.value(i) == id {
                return Ok(Genome::from_json(
                    gs.value(i),
                    &format!("{} genome {id}", path.display()),
                )?);
            }
        }
    }
    bail!("{}: no genome with id {id}", path.display())
}

/// `swarmtrace export genome`.
pub fn cli(a: ExportArgs) -> Result<()> {
    if let Some(out) = &a.out {
        crate::store::check_output_file(out, &[&a.file])?;
    }
    let is_parquet = a.file.extension().is_some_and(|e| e == "parquet");
    let name = a.file.display().to_string();
    let g = match (is_parquet, a.id) {
        (true, Some(id)) => genome_from_parquet(&a.file, id)?,
        (true, None) => bail!("{name}: a Parquet file holds many genomes; pass --id ID"),
        (false, Some(_)) => {
            bail!("--id applies to a genomes.parquet; {name} is read as one genome JSON file")
        }
        (false, None) => Genome::read(&a.file)?,
    };
    let task = task_of(&g).with_context(|| {
        format!(
            "{name}: the genome has {} inputs; no task has that many sensors (aggregation 17, resource-sharing 26)",
            g.n_inputs()
        )
    })?;
    g.validate(task, &name)?;
    let text = match a.format {
        ExportFormat::Json => to_json(&g, task),
        ExportFormat::Dot => to_dot(&g, task, a.show_disabled),
    };
    match &a.out {
        Some(p) => {
            crate::store::write_atomic(p, text.as_bytes())
                .with_context(|| format!("writing {}", p.display()))?;
            crate::cli::note!("wrote {}", p.display());
        }
        None => crate::out!("{text}"),
    }
    Ok(())
}
