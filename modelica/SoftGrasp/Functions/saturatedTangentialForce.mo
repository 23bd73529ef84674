within SoftGrasp.Functions;
function saturatedTangentialForce "Tangential force on the fingertip along one tangent axis: stick spring-damper (eq. 10) saturated at the Coulomb limit (eq. 9)"
  input Real w(unit = "m") "Tangential deformation: contact point minus sticking anchor";
  input Real wDot(unit = "m/s") "Rate of w";
  input Real fn(unit = "N") "Normal force";
  input Real mu(unit = "1") "Coulomb friction coefficient";
  input Real kt(unit = "N/m") "Tangential stick stiffness";
  input Real ct(unit = "N.s/m") "Tangential stick damping";
  output Real ft(unit = "N") "Tangential force acting on the fingertip";
protected
  Real trial(unit = "N") "Stick force if it were not limited";
  Real limit(unit = "N") "Slip threshold mu*fn";
algorithm
  trial := -(kt*w + ct*wDot);
  limit := mu*max(fn, 0);
  // In slip the anchor follows the contact point (see SingleContact), so the saturated stick force
  // equals the Coulomb force -mu*fn*V_t/|V_t| of eq. 9.
  ft := min(max(trial, -limit), limit);
end saturatedTangentialForce;
