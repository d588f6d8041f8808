"""SVM's hardware stages in Python, where the vendor stacks are Python: the robot stage's
`stretch` backend (`svm_hw.stretch_robot`, over stretch_body) and the camera stage's `d405`
backend (`svm_hw.d405`, over pyrealsense2). Both speak the stage protocol of the Rust
`svm-stage` runtime (`svm_hw.stage`) and the `shm-types` messages (`svm_hw.messages`)."""
