<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="damper"
  guid="{b1e7c3a4-5d2f-4e8a-9c61-0d3f7a2e4b10}"
  description="LOLI damper: force F(v, a, ...) of a shock absorber identified by LOLIMOT from rig data"
  author="the loli project"
  version="0.2.0"
  license="MIT OR Apache-2.0 (see documentation/licenses)"
  generationTool="loli 0.2.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <ModelExchange
    modelIdentifier="damper"
    completedIntegratorStepNotNeeded="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="true"
    canNotUseMemoryManagementFunctions="true"/>
  <CoSimulation
    modelIdentifier="damper"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="true"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="m"><BaseUnit m="1"/><DisplayUnit name="mm" factor="1000"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/><DisplayUnit name="mm/s" factor="1000"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/><DisplayUnit name="kN" factor="0.001"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/><DisplayUnit name="kN.s/m" factor="0.001"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/><DisplayUnit name="kJ" factor="0.001"/></Unit>
    <Unit name="W"><BaseUnit kg="1" m="2" s="-3"/></Unit>
    <Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Length"><Real quantity="Length" unit="m" displayUnit="mm"/></SimpleType>
    <SimpleType name="Velocity"><Real quantity="Velocity" unit="m/s" displayUnit="mm/s"/></SimpleType>
    <SimpleType name="Acceleration"><Real quantity="Acceleration" unit="m/s2"/></SimpleType>
    <SimpleType name="Force"><Real quantity="Force" unit="N"/></SimpleType>
    <SimpleType name="Damping"><Real quantity="TranslationalDampingConstant" unit="N.s/m"/></SimpleType>
    <SimpleType name="Mass"><Real quantity="Mass" unit="kg"/></SimpleType>
    <SimpleType name="Energy"><Real quantity="Energy" unit="J"/></SimpleType>
    <SimpleType name="Power"><Real quantity="Power" unit="W"/></SimpleType>
    <SimpleType name="Temperature"><Real quantity="ThermodynamicTemperature" unit="degC" min="-273.15"/></SimpleType>
    <SimpleType name="Control"><Real quantity="Control" unit="1"/></SimpleType>
    <SimpleType name="DamperChoice">
      <Enumeration quantity="DamperParameterFile">
        <!-- damper items: `loli pack` writes one item per packed parameter file -->
        <Item name="damper" value="1" description="resources/damper.json"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Parameter files loaded, states saved and restored"/>
    <Category name="logStatusWarning" description="Warnings, e.g. inputs outside the training box"/>
    <Category name="logStatusError" description="Errors: bad inputs, bad files, illegal call sequences"/>
    <Category name="logAll" description="Everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="v" valueReference="0" causality="input" variability="continuous" description="Relative velocity dl/dt, positive in extension (rebound)"><Real declaredType="Velocity" start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="a" valueReference="1" causality="input" variability="continuous" description="Relative acceleration d2l/dt2"><Real declaredType="Acceleration" start="0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="l" valueReference="2" causality="input" variability="continuous" description="Damper length / displacement in the coordinates of the training data (used only if the parameter file has an input l)"><Real declaredType="Length" start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="u" valueReference="3" causality="input" variability="continuous" description="Control signal of a semi-active damper, in the unit of the parameter file's control input (used only if the file maps an input to u)"><Real declaredType="Control" start="0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="T" valueReference="4" causality="input" variability="continuous" description="Oil temperature (used only if the parameter file maps an input to T)"><Real declaredType="Temperature" start="20"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="F" valueReference="5" causality="output" variability="continuous" initial="calculated" description="Damper force, positive in rebound (tension)"><Real declaredType="Force"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="dF_dv" valueReference="6" causality="output" variability="continuous" initial="calculated" description="Exact partial derivative of F with respect to v"><Real declaredType="Damping"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="dF_da" valueReference="7" causality="output" variability="continuous" initial="calculated" description="Exact partial derivative of F with respect to a (negative for hysteresis)"><Real declaredType="Mass"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="energy" valueReference="8" causality="output" variability="continuous" initial="calculated" description="Dissipated energy, integral of F*v dt (the continuous state in Model Exchange)"><Real declaredType="Energy"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="parameterFile" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="LOLI parameter file (path or file: URI) to use instead of the packed one chosen by 'damper'; empty: the packed one"><String start=""/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="damper" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="Which packed parameter file to use (parameterFile, when set, wins)"><Enumeration declaredType="DamperChoice" start="1"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="damper_fingerprint" valueReference="11" causality="output" variability="discrete" initial="calculated" description="Fingerprint of the parameter file in use: its FNV-1a hash folded to 31 bits, as `loli pack` and the model card print it"><Integer/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="power" valueReference="9" causality="local" variability="continuous" initial="calculated" description="Dissipated power F*v, der(energy)"><Real declaredType="Power" derivative="9"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="6" dependencies="1 2 3 4 5 9"/>
      <Unknown index="7" dependencies="1 2 3 4 5 9"/>
      <Unknown index="8" dependencies="1 2 3 4 5 9"/>
      <Unknown index="9" dependencies="9"/>
      <Unknown index="12" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="13" dependencies="1 2 3 4 5 9"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="6" dependencies="1 2 3 4 5 9 10 11"/>
      <Unknown index="7" dependencies="1 2 3 4 5 9 10 11"/>
      <Unknown index="8" dependencies="1 2 3 4 5 9 10 11"/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="12" dependencies="10 11"/>
      <Unknown index="13" dependencies="1 2 3 4 5 9 10 11"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
