"""The paper's case study (section IV): timeline, config, stages, record, metrics, outputs, sweep chunks."""
