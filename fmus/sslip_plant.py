"""SslipPlant FMU: the S-SLIP plant of paper Sec. II (plant.components.SslipPlantComponent) behind FMI."""
from fmus.base import ComponentSlave
from plant.components import SslipPlantComponent


class SslipPlant(ComponentSlave):
    component_class = SslipPlantComponent
