//! Interchange solution files (being written).
