"""Runners that drive a built Diagram (or the learning pipeline) through an experiment: the
guidance figures (3.4.1), the friction experiment (3.4.2), the safety stop, acquisition, trials and
sessions (6.1.2), the learning tables (chapter 4). See docs/architecture.md."""
