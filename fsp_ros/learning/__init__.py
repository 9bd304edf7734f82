"""The forward-kinematics network: data, the numpy model, its cache; torch only in training."""
