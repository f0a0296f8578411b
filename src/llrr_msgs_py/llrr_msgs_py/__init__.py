"""Interface contract of the LLRR digital twin: names, topics, QoS and conversions."""
