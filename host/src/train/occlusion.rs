//! Training of the occlusion-edge classifier and its bundle section.
