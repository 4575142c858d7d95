<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="hand_eha" guid="{hand-written-eha-1}"
  description="A hand-written EHA: first-order motor, compressible oil, Karnopp friction with a Stribeck drop (30 kg)"
  generationTool="hand" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="hand_eha" canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false"/>
  <UnitDefinitions>
    <Unit name="V"/><Unit name="N"/><Unit name="m"/><Unit name="m/s"/><Unit name="Pa"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="motor_voltage" valueReference="0" causality="input" variability="continuous"><Real unit="V" start="0"/></ScalarVariable>
    <ScalarVariable name="load_force" valueReference="1" causality="input" variability="continuous"><Real unit="N" start="0"/></ScalarVariable>
    <ScalarVariable name="position" valueReference="2" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="velocity" valueReference="3" causality="output" variability="continuous" initial="calculated"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="pressure_difference" valueReference="4" causality="output" variability="continuous" initial="calculated"><Real unit="Pa"/></ScalarVariable>
    <ScalarVariable name="position_start" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3"/><Unknown index="4"/><Unknown index="5"/></Outputs>
    <InitialUnknowns><Unknown index="3"/><Unknown index="4"/><Unknown index="5"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
