"""fourwia_diagnosis: per-wheel in-wheel-motor fault diagnosis (paper Sec. 3), core + node.

Core (pure Python, no rclpy): ``estimator.FaultDiagnoser`` composing ``conditioning`` (speed
fusion, input low-pass), ``observer`` (eq. 13, 17), ``friction`` (eq. 24, mu_bar of eq. 33),
``gain`` (eq. 33-39) and ``decision``; ``pairing`` (sample / command pairing); ``config``.
Node: ``diagnosis_node``.
"""
