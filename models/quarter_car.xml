<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="quarter_car"
  guid="{c4a9e2f1-7b3d-4c6e-8a15-2e9b0f4d6c20}"
  description="Quarter car with a LOLI damper F(v, a, ...); the relative acceleration is solved from the implicit equation by Newton iteration inside the FMU"
  generationTool="loli 0.1.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="quarter_car"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Parameter files loaded, well-posedness margin, states saved and restored"/>
    <Category name="logStatusWarning" description="Warnings, e.g. damper inputs outside the training box"/>
    <Category name="logStatusError" description="Errors: Newton failures, ill-posed masses, bad inputs, illegal call sequences"/>
    <Category name="logAll" description="Everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="4" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="z0" valueReference="0" causality="input" variability="continuous" description="Road height (used when road = 0)"><Real unit="m" start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="u" valueReference="1" causality="input" variability="continuous" description="Damper control signal (used if the damper parameter file maps an input to u)"><Real start="0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="T" valueReference="2" causality="input" variability="continuous" description="Damper oil temperature (used if the damper parameter file maps an input to T)"><Real unit="degC" start="20"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="m1" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="Unsprung (wheel) mass"><Real unit="kg" start="40" min="0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="m2" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="Sprung (body) mass of the quarter"><Real unit="kg" start="300" min="0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="k1" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="Tyre stiffness"><Real unit="N/m" start="200000" min="0"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="k2" valueReference="13" causality="parameter" variability="fixed" initial="exact" description="Suspension spring stiffness"><Real unit="N/m" start="20000" min="0"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="road_frequency" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="Frequency of the harmonic road (road = 1)"><Real unit="Hz" start="2"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="road_amplitude" valueReference="15" causality="parameter" variability="fixed" initial="exact" description="Amplitude of the harmonic road (road = 1), height of the bump (road = 3)"><Real unit="m" start="0.005"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="vehicle_speed" valueReference="16" causality="parameter" variability="fixed" initial="exact" description="Vehicle speed over the ISO 8608 road and the bump"><Real unit="m/s" start="20"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="bump_length" valueReference="17" causality="parameter" variability="fixed" initial="exact" description="Length of the cosine bump (road = 3)"><Real unit="m" start="0.5"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="bump_start" valueReference="18" causality="parameter" variability="fixed" initial="exact" description="Time at which the wheel reaches the bump (road = 3)"><Real unit="s" start="0.5"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="internal_step" valueReference="19" causality="parameter" variability="fixed" initial="exact" description="Fixed RK4 step (integrator = 1) or the first trial step of the adaptive integrator; each stage solves the implicit acceleration"><Real unit="s" start="0.0001" min="0"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="damper_length_offset" valueReference="20" causality="parameter" variability="fixed" initial="exact" description="Damper length at static equilibrium in the coordinates of the training data (for models with an input l)"><Real unit="m" start="0"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="road" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="Road: 0 external input z0, 1 harmonic, 2 ISO 8608 random, 3 cosine bump"><Integer start="1" min="0" max="3"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="road_class" valueReference="1" causality="parameter" variability="fixed" initial="exact" description="ISO 8608 road class, 1 = A ... 8 = H (road = 2)"><Integer start="3" min="1" max="8"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="road_seed" valueReference="2" causality="parameter" variability="fixed" initial="exact" description="Random seed of the ISO 8608 road phases (road = 2)"><Integer start="1"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="parameterFile" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="LOLI damper parameter file (path or file: URI) to use instead of the packed resources/damper.json; empty: the packed one"><String start=""/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="z1" valueReference="100" causality="output" variability="continuous" initial="calculated" description="Unsprung mass position from static equilibrium"><Real unit="m"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="z2" valueReference="101" causality="output" variability="continuous" initial="calculated" description="Sprung mass position from static equilibrium"><Real unit="m"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="z1_dot" valueReference="102" causality="output" variability="continuous" initial="calculated" description="Unsprung mass velocity"><Real unit="m/s"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="z2_dot" valueReference="103" causality="output" variability="continuous" initial="calculated" description="Sprung mass velocity"><Real unit="m/s"/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="z1_ddot" valueReference="104" causality="output" variability="continuous" initial="calculated" description="Unsprung mass acceleration"><Real unit="m/s2"/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="z2_ddot" valueReference="105" causality="output" variability="continuous" initial="calculated" description="Sprung mass (body) acceleration"><Real unit="m/s2"/></ScalarVariable>
    <!-- 25 --><ScalarVariable name="l" valueReference="106" causality="output" variability="continuous" initial="calculated" description="Damper deflection l = z2 - z1 (positive in extension)"><Real unit="m"/></ScalarVariable>
    <!-- 26 --><ScalarVariable name="l_dot" valueReference="107" causality="output" variability="continuous" initial="calculated" description="Damper relative velocity"><Real unit="m/s"/></ScalarVariable>
    <!-- 27 --><ScalarVariable name="l_ddot" valueReference="108" causality="output" variability="continuous" initial="calculated" description="Damper relative acceleration, solved from the implicit equation"><Real unit="m/s2"/></ScalarVariable>
    <!-- 28 --><ScalarVariable name="F_d" valueReference="109" causality="output" variability="continuous" initial="calculated" description="Damper force of the model (positive in rebound), including its force at rest"><Real unit="N"/></ScalarVariable>
    <!-- 29 --><ScalarVariable name="F_tyre" valueReference="110" causality="output" variability="continuous" initial="calculated" description="Dynamic tyre force k1*(z0 - z1)"><Real unit="N"/></ScalarVariable>
    <!-- 30 --><ScalarVariable name="z0_road" valueReference="111" causality="output" variability="continuous" initial="calculated" description="Road height in use (built-in profile or the input z0)"><Real unit="m"/></ScalarVariable>
    <!-- 31 --><ScalarVariable name="wellposedness_margin" valueReference="112" causality="output" variability="continuous" initial="calculated" description="Smallest 1 + mu*dF/da seen so far (must stay > 0 for a unique acceleration)"><Real/></ScalarVariable>
    <!-- 32 --><ScalarVariable name="W_road" valueReference="113" causality="output" variability="continuous" initial="calculated" description="Work done by the road on the tyre"><Real unit="J"/></ScalarVariable>
    <!-- 33 --><ScalarVariable name="E_damper" valueReference="114" causality="output" variability="continuous" initial="calculated" description="Damper energy, integral of F_d * l_dot dt (dissipated heat plus the work of the force at rest)"><Real unit="J"/></ScalarVariable>
    <!-- 34 --><ScalarVariable name="E_stored" valueReference="115" causality="output" variability="continuous" initial="calculated" description="Kinetic energy plus spring and tyre energy, from static equilibrium"><Real unit="J"/></ScalarVariable>
    <!-- 35 --><ScalarVariable name="newton_iterations" valueReference="100" causality="output" variability="discrete" initial="calculated" description="Largest number of Newton iterations in a stage of the last internal step"><Integer/></ScalarVariable>
    <!-- 36 --><ScalarVariable name="newton_iterations_mean" valueReference="116" causality="output" variability="continuous" initial="calculated" description="Mean Newton iterations per solve so far"><Real/></ScalarVariable>
    <!-- 37 --><ScalarVariable name="integrator" valueReference="3" causality="parameter" variability="fixed" initial="exact" description="Integrator: 0 adaptive Dormand-Prince 5(4) with error control (rtol, atol), 1 fixed-step RK4 with internal_step (refused beyond its stability limit)"><Integer start="0" min="0" max="1"/></ScalarVariable>
    <!-- 38 --><ScalarVariable name="rtol" valueReference="21" causality="parameter" variability="fixed" initial="exact" description="Relative tolerance of the adaptive integrator's local error"><Real start="1e-6" min="1e-14" max="0.1"/></ScalarVariable>
    <!-- 39 --><ScalarVariable name="atol" valueReference="22" causality="parameter" variability="fixed" initial="exact" description="Absolute tolerance of the adaptive integrator's local error (in the states' units)"><Real start="1e-9" min="1e-300"/></ScalarVariable>
    <!-- 40 --><ScalarVariable name="max_stages" valueReference="4" causality="parameter" variability="fixed" initial="exact" description="Work budget: at most this many integrator stages (each a Newton solve) per fmi2DoStep; beyond it the step is discarded"><Integer start="10000000" min="7"/></ScalarVariable>
    <!-- 41 --><ScalarVariable name="internal_steps" valueReference="101" causality="output" variability="discrete" initial="calculated" description="Internal integrator steps taken so far"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="27"/>
      <Unknown index="28"/>
      <Unknown index="29"/>
      <Unknown index="30"/>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="41"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="27"/>
      <Unknown index="28"/>
      <Unknown index="29"/>
      <Unknown index="30"/>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="41"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
