"""The paper's experiments, each returning our numbers beside the paper's."""
