"""What the trainee sees (thesis 6.1.2): the laparoscope's camera model (:mod:`.scope`) and the
trial video (:mod:`.video`), pure (no Drake); the Drake side is
:mod:`iras_drake.systems.laparoscope`."""
