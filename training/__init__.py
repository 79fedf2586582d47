"""Training and ONNX export of the learned estimators of mocapd.

Xiao & Zarar, "Machine Learning for Placement-insensitive Inertial Motion Capture":
method 1 (the hybrid, predicting each sensor's displacement) and method 2 (end-to-end
joint angles). The feature layout is never computed here: it is read from the feature
spec that every dataset carries (written by the Rust crate ``mocap-infer``) and only
narrowed by channel name.
"""
