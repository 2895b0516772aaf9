format: valet-rig
version: 1
name: surround-sample
description: "Imported from the surround-view-system-introduction sample (4 x 960x640 fisheye). Vehicle geometry and the rear-axle origin are assumed: car rectangle 2 m x 5 m from the bird's-eye layout, rear axle 1.0 m ahead of its rear edge, wheelbase 2.9 m. Extrinsics are rigid poses fitted to the sample's bird's-eye homographies over the cloth; the original homographies are kept as ground_homography."
vehicle:
  length: 5
  width: 2
  wheelbase: 2.8999999999999999
  track: 1.6499999999999999
  front_overhang: 1.1000000000000001
  rear_overhang: 1
  max_steer_deg: 33
cameras:
  - name: front
    model: kannala_brandt
    width: 960
    height: 640
    max_fov_deg: 204.20215818461563
    intrinsics:
      fx: 302.45305983229298
      fy: 320.74618594392325
      cx: 496.64001463163459
      cy: 331.19980984361649
      k1: -0.043735601598704078
      k2: 0.021692522970939803
      k3: -0.026388839028513571
      k4: 0.0084123126605702321
    extrinsics:
      translation: [4.0420576843892544, 0.18985483370666179, 0.67825615807596495]
      rotation_wxyz: [-0.48552618623750537, 0.53315754677571736, -0.5575366403320845, 0.41129095234514212]
    ground_homography: [0.03756386881589599, -1.0130009547462666, 0.11490655687946748, -0.19788658845856752, 0.094905597453613585, 1.4551927754797704, 0.98121245853865879, 0.060500651644188996, -3.8288284390966663]
    ground_homography_note: vehicle ground (x, y, 1) in m -> camera-frame point (up to a positive scale) as the sample's bird's-eye homography sees it; project it with the camera model. Fitted by the sample to 4 clicked points; the rigid extrinsics reproduce it over the cloth to 0.83 px median, 2.33 px max (1 cm/px).
  - name: rear
    model: kannala_brandt
    width: 960
    height: 640
    max_fov_deg: 217.79850176005417
    intrinsics:
      fx: 304.34907840374234
      fy: 324.7772617679546
      cx: 481.33979392511606
      cy: 316.46476882040702
      k1: -0.041568299226312187
      k2: 0.0031480645089822291
      k3: -0.0023982702848139551
      k4: 2.3821781880039081e-05
    extrinsics:
      translation: [-0.51098996179473011, 0.053131569949066426, 0.9407262262785594]
      rotation_wxyz: [0.32761080873420534, -0.63937003161341832, -0.62673994975220004, 0.30178495002200872]
    ground_homography: [0.035766248918959596, 1.0177628948924338, -0.055339420790241976, 0.59773257436853366, 0.00088217422892192677, 1.0438960723676347, -0.77268172902829868, 0.039859035000668001, 0.23623681067813382]
    ground_homography_note: vehicle ground (x, y, 1) in m -> camera-frame point (up to a positive scale) as the sample's bird's-eye homography sees it; project it with the camera model. Fitted by the sample to 4 clicked points; the rigid extrinsics reproduce it over the cloth to 1.62 px median, 5.34 px max (1 cm/px).
  - name: left
    model: kannala_brandt
    width: 960
    height: 640
    max_fov_deg: 173.85642993690936
    intrinsics:
      fx: 303.34009006384287
      fy: 322.29678244636966
      cx: 486.49280066241465
      cy: 323.88095214561167
      k1: -0.035510560636666778
      k2: -0.019848228876245811
      k3: 0.026080053057044101
      k4: -0.009718376274232875
    extrinsics:
      translation: [2.3885863961468514, 1.0731801930852318, 1.0097960532088472]
      rotation_wxyz: [0.35220918042370242, -0.93548563190986955, 0.026167532282553425, -0.011427421830726198]
    ground_homography: [0.98696109626431072, -0.025685796042812899, -2.3615665043967939, -0.041214401999228656, -0.73480064860761252, 1.5388286760119665, 0.040084698739956112, 0.63952527201376963, -0.021600615983943392]
    ground_homography_note: vehicle ground (x, y, 1) in m -> camera-frame point (up to a positive scale) as the sample's bird's-eye homography sees it; project it with the camera model. Fitted by the sample to 4 clicked points; the rigid extrinsics reproduce it over the cloth to 1.30 px median, 4.82 px max (1 cm/px).
  - name: right
    model: kannala_brandt
    width: 960
    height: 640
    max_fov_deg: 220
    intrinsics:
      fx: 302.90778983957682
      fy: 322.50139109237318
      cx: 457.9976569729007
      cy: 310.01321001054703
      k1: -0.041177772399310822
      k2: 0.0046179881138489094
      k3: -0.0044499171471619296
      k4: 0.0008231673850607555
    extrinsics:
      translation: [2.3083321007340674, -0.98033193695763887, 1.0141663618680394]
      rotation_wxyz: [0.014479525796937698, 0.0025573797685216389, -0.9328568908057, 0.35994697445281826]
    ground_homography: [-1.0157809805065479, -0.018762025291690635, 2.272245743069703, -0.014764930878801758, 0.74255415884369136, 1.4440014590814183, -0.026369796053656608, -0.6748462421752639, 0.16888207018284773]
    ground_homography_note: vehicle ground (x, y, 1) in m -> camera-frame point (up to a positive scale) as the sample's bird's-eye homography sees it; project it with the camera model. Fitted by the sample to 4 clicked points; the rigid extrinsics reproduce it over the cloth to 1.36 px median, 3.19 px max (1 cm/px).
