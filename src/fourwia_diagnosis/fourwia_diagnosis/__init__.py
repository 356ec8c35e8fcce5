"""fourwia_diagnosis: per-wheel in-wheel-motor fault diagnosis (paper Sec. 3), pure core."""

from fourwia_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_model.contracts import DiagnosisOutput

__all__ = ['DiagnosisConfig', 'DiagnosisOutput', 'FaultDiagnoser', 'load_diagnosis_config']
