"""State estimation (thesis 4.2): attitude EKF, high-pass velocity filter, height Kalman filter (``ekf``)."""
