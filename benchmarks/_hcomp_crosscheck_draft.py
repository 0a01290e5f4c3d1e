import numpy as np, warp as wp, math
wp.config.quiet = True
from wamhand_warp import robot
from wamhand_warp.scene import SceneCfg, SimCfg
from wamhand_warp.engine import NewtonEngine
from wamhand_warp.hand_model import compute_hand_model
from wamhand_warp.clik import arm_kinematics
eng=NewtonEngine(SceneCfg(grasp=False), SimCfg())
s=eng.signals; dt=eng.dt; d=eng.solver.mj_data
q0=eng.init.arm_q.copy(); h0=eng.init.hand_q.copy()
errs=[]; stat=[]
base=np.asarray(eng.scene_cfg.base_position)
for k in range(1500):
    t=k*dt
    aq=q0.copy(); aq[3]+=0.3*math.sin(2*math.pi*1.0*t); aq[5]+=0.4*math.sin(2*math.pi*1.3*t); aq[0]+=0.3*math.sin(2*math.pi*0.8*t)
    hr=h0.copy()
    for f,i in enumerate(robot.FINGER_INNER_INDEX): hr[i]=0.6+0.4*math.sin(2*math.pi*1.5*t+f)
    eng.set_references(wp.array(aq[None],dtype=wp.float32), wp.array(np.zeros((1,7)),dtype=wp.float32), wp.array(hr[None],dtype=wp.float32))
    # state before the step
    qa=s.arm_q.numpy()[0].astype(np.float64).copy(); qad=s.arm_qd.numpy()[0].astype(np.float64).copy()
    qh=s.hand_q.numpy()[0].astype(np.float64).copy(); qhd=s.hand_qd.numpy()[0].astype(np.float64).copy()
    eng.step()
    if k<600 or k%10: continue
    qacc=d.qacc.copy(); qaa=qacc[:7]; qha=qacc[7:15]
    kin=arm_kinematics(qa[None], qad[None])
    F=kin["frames"][0,7]; J=kin["jacobian"][0].astype(np.float64); jdqd=kin["jacobian_dot_qd"][0]
    pos=F[:3]+base; quat=F[3:]
    tw=J@qad; ac=J@qaa+jdqd
    full=compute_hand_model(pos,quat,tw,ac,qh,qhd,qha,full=True)["h_comp"]
    st=compute_hand_model(pos,quat,tw,ac,qh,qhd,qha,full=False)["h_comp"]
    W=s.wrist_wrench.numpy()[0].astype(np.float64)
    errs.append(W-full); stat.append(W-st)
errs=np.array(errs); stat=np.array(stat)
print("full max err F", np.abs(errs[:,:3]).max(), "M", np.abs(errs[:,3:]).max())
print("static residual F", np.abs(stat[:,:3]).max(), "M", np.abs(stat[:,3:]).max())
