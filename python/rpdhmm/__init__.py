"""rpdhmm: reference-point-dependent trajectory HMMs (Sugiura, Iwahashi, Kashioka, IROS 2011)."""
