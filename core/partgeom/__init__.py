"""Part geometry synthesis (§6): voxel grids in part boxes, SARF, the GeoEnc / GeoDec / GeoMap
networks, their training, and meshes for the parts of any hierarchy."""
