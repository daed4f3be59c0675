"""Forward and back projection of a voxel grid through the cameras."""
