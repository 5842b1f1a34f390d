# Velodyne HDL-64E (SemanticKITTI), nominal two-block table
# Sources: datasets.md §2: upper 32 beams 1/3 deg apart from +2.0, lower 32 beams 1/2 deg apart from -8.83; 120 m; 10 Hz; KITTI mount 1.73 m; <2 cm error, 2 mm resolution. Per-unit azimuth offsets (+-10 deg in real calibrations) are unit-specific and left at 0; 2048 columns is the usual range-image width.
name: hdl64e
description: Velodyne HDL-64E (SemanticKITTI), nominal two-block table
dataset: SemanticKITTI
columns: 2048        # firings per revolution
rate_hz: 10.0
min_range: 2.5       # m
max_range: 120.0     # m
range_noise: 0.02    # m, standard deviation
range_resolution: 0.002  # m, quantisation step
mount_height: 1.73    # m above the ground
# elevation of each beam in degrees, in the sensor's beam (ring) order
elevation_deg: [2.000, 1.667, 1.333, 1.000, 0.667, 0.333, 0.000, -0.333, -0.667, -1.000, -1.333, -1.667, -2.000, -2.333, -2.667, -3.000, -3.333, -3.667, -4.000, -4.333, -4.667, -5.000, -5.333, -5.667, -6.000, -6.333, -6.667, -7.000, -7.333, -7.667, -8.000, -8.333, -8.833, -9.333, -9.833, -10.333, -10.833, -11.333, -11.833, -12.333, -12.833, -13.333, -13.833, -14.333, -14.833, -15.333, -15.833, -16.333, -16.833, -17.333, -17.833, -18.333, -18.833, -19.333, -19.833, -20.333, -20.833, -21.333, -21.833, -22.333, -22.833, -23.333, -23.833, -24.333]
