"""fourwia_diagnosis: per-wheel in-wheel-motor fault diagnosis (paper Sec. 3), pure core."""

from fourwia_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from fourwia_diagnosis.estimator import DiagnosisOutput, FaultDiagnoser

__all__ = ['DiagnosisConfig', 'DiagnosisOutput', 'FaultDiagnoser', 'load_diagnosis_config']
