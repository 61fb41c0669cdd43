<?xml version="1.0" encoding="UTF-8"?>
<!-- The ego's vehicle type, loaded into every sncosim scene.
     While SUMO drives the ego (the 'expert' log and the first second of every scene) it is a
     deliberate, smooth driver: Extended IDM with a jerk limit, 1.5 s time headway, no dawdling.
     Size matches sncosim.types.VehicleParams (4.8 m x 1.9 m). -->
<additional>
    <vType id="sncosim_ego" vClass="passenger" length="4.8" width="1.9" minGap="2.5"
           carFollowModel="EIDM" accel="2.0" decel="3.0" emergencyDecel="8.0" tau="1.5" sigma="0"
           speedFactor="1" speedDev="0" maxSpeed="50" jerkmax="3" color="255,0,0"/>
</additional>
