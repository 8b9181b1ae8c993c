"""Benchmarks: the paper's static protocol (Tables 2 and 3) and peers on the same scenes."""
