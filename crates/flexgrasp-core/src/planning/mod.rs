//! Motion planning in joint space over a collision world (being built: issue 5).
