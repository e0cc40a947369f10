"""The paper's TBG protocols (and the sampled-data variant, and linear consensus)."""
