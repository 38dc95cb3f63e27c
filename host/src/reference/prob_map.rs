//! Float reference of the probability map.
