"""The shared model: frames and CRS, GPS time, the rotation convention, the trajectory and the georeferencing of equations (1) and (2), the cell grid."""
