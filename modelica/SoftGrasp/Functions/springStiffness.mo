within SoftGrasp.Functions;
function springStiffness "Small-strain stiffness of one edge spring of a tetrahedral mass-spring body"
  input Real E(unit = "Pa") "Young's modulus of the material";
  input Real Ve(unit = "m3") "Volume attributed to the edge: sum over the tetrahedra sharing it of V_tet/6";
  input Real L0(unit = "m") "Rest length of the edge";
  input Real alpha(unit = "1") "Calibration factor of the network (orchestrator/modelgen.py documents and tests it)";
  output Real k(unit = "N/m") "Edge stiffness";
algorithm
  // Energy equivalence: a uniaxial strain eps along the edge stores E*eps^2/2 per volume, so
  // k*L0^2*eps^2/2 = alpha*E*Ve*eps^2/2 gives k = alpha*E*Ve/L0^2 (van Gelder's construction).
  k := alpha*E*Ve/L0^2;
end springStiffness;
