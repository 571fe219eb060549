# yaml-language-server: $schema=./rig.schema.json
# The simulated rig with a simulated EMG amplifier beside it (docs/lsl.md): the amplifier runs
# in its own process, as a lab's amplifier app does, and sends two channels of surface EMG over
# Lab Streaming Layer (biceps femoris BF, the knee's flexor; vastus lateralis VL, its
# extensor); every trial records them, and exotrial's own channels and markers go out as
# LSL streams for LabRecorder.
name: sim-emg
backend: sim
drive:
  I_arm: 0.185
  torque_limit: 20.0
lsl:
  outlets: true
  simulated_emg:
    name: exotrial-sim-emg
    rate_hz: 2000
  record:
    - type: EMG
      name: exotrial-sim-emg
      channels: 2
      rate_hz: 2000
      labels: [BF, VL]
      unit: V
      electrodes:
        BF: "biceps femoris, long head (knee flexor), SENIAM placement (simulated)"
        VL: "vastus lateralis (knee extensor), SENIAM placement (simulated)"
  cocontraction: {stream: exotrial-sim-emg, flexor: BF, extensor: VL}
