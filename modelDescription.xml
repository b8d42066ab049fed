<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="damper"
  guid="{b1e7c3a4-5d2f-4e8a-9c61-0d3f7a2e4b10}"
  description="LOLI damper: force F(v, a, ...) of a shock absorber identified by LOLIMOT from rig data"
  generationTool="loli 0.1.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="damper"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="true"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Parameter files loaded, states saved and restored"/>
    <Category name="logStatusWarning" description="Warnings, e.g. inputs outside the training box"/>
    <Category name="logStatusError" description="Errors: bad inputs, bad files, illegal call sequences"/>
    <Category name="logAll" description="Everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="v" valueReference="0" causality="input" variability="continuous" description="Relative velocity dl/dt, positive in extension (rebound)"><Real unit="m/s" start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="a" valueReference="1" causality="input" variability="continuous" description="Relative acceleration d2l/dt2"><Real unit="m/s2" start="0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="l" valueReference="2" causality="input" variability="continuous" description="Damper length / displacement in the coordinates of the training data (used only if the parameter file has an input l)"><Real unit="m" start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="u" valueReference="3" causality="input" variability="continuous" description="Control signal of a semi-active damper (used only if the parameter file maps an input to u)"><Real start="0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="T" valueReference="4" causality="input" variability="continuous" description="Oil temperature (used only if the parameter file maps an input to T)"><Real unit="degC" start="20"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="F" valueReference="5" causality="output" variability="continuous" initial="calculated" description="Damper force, positive in rebound (tension)"><Real unit="N"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="dF_dv" valueReference="6" causality="output" variability="continuous" initial="calculated" description="Exact partial derivative of F with respect to v"><Real unit="N.s/m"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="dF_da" valueReference="7" causality="output" variability="continuous" initial="calculated" description="Exact partial derivative of F with respect to a (negative for hysteresis)"><Real unit="kg"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="energy" valueReference="8" causality="output" variability="continuous" initial="calculated" description="Dissipated energy, integral of F*v dt"><Real unit="J"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="parameterFile" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="LOLI parameter file (path or file: URI) to use instead of the packed resources/damper.json; empty: the packed one"><String start=""/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="6" dependencies="1 2 3 4 5"/>
      <Unknown index="7" dependencies="1 2 3 4 5"/>
      <Unknown index="8" dependencies="1 2 3 4 5"/>
      <Unknown index="9" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
