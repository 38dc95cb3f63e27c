//! Far-to-near fusion of the layers' edge maps (spec §0, §1).
