//! Float reference of the whole chain.
