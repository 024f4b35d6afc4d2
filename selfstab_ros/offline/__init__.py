"""Offline analysis of recorded logs: the what-if and learning, fed as the node is."""
