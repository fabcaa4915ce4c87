"""Speed benchmarks (`twin bench …`), each reporting ratios against a raw baseline measured in the same run."""
