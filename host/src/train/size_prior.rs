//! Learning the pseudo-distance size prior from training boxes and its bundle section.
