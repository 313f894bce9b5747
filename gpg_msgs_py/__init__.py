"""gpg_msgs_py: the wire format of the runtime over common_interfaces types: features, state topics, names, QoS, CDR fast paths."""
