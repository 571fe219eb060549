"""Lab Streaming Layer: exotrial's channels and markers out, the lab's EMG and motion capture
in, from the session side only (the device worker never imports pylsl). docs/lsl.md."""
