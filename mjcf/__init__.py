"""The MuJoCo model of the quarter car: MJCF template filled from the vehicle definition."""
