//! Export to OBJ + MTL.
