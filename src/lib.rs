//! parcel-lift: the co-simulation master and what the CLI is built from.

pub mod error;
pub mod inspect;
pub mod fmu_backend;
pub mod bench;
pub mod master;
pub mod limits;
pub mod criterion;
pub mod sensors;
pub mod scenario_file;
pub mod plants;
pub mod record;
pub mod plot;
pub mod experiments;
pub mod beliefs;
pub mod cross_sim;
pub mod figures;
pub mod report;
pub mod journal;
pub mod envelope;
pub mod campaign;
pub mod campaign_parquet;
pub mod campaign_report;
pub mod campaign_cli;
pub mod physics_check;
pub mod video;
