//! Grasp planning: candidate grasps on a mesh for a gripper and their quality (being built: issue 6).
