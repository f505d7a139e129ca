//! Monte Carlo path-traced reference (placeholder until it lands).
