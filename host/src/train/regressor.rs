//! Training of the proposal regression forest and its bundle section.
