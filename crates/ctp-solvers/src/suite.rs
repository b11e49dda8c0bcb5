//! Shared problem suite (being written).
