$schema: "https://json-schema.org/draft/2020-12/schema"
description: grip workflow configuration
type: object
properties:
  dataset:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
    description: dataset name; results go to results/<dataset>/
  body_model:
    type: object
    properties:
      name:
        type: string
        enum: [anny, smplx]
        default: anny
      smplx_dir:
        type: [string, "null"]
        default: null
        description: folder with the user's SMPLX_{NEUTRAL,MALE,FEMALE}.npz (smplx only)
      gender:
        type: string
        enum: [neutral, male, female]
        default: neutral
    additionalProperties: false
  meshes:
    type: object
    properties:
      scale:
        type: number
        exclusiveMinimum: 0
        default: 1.0
      face_budget:
        type: integer
        minimum: 100
        default: 20000
    additionalProperties: false
    default: {}
  sensors:
    type: object
    properties:
      hand_input:
        type: string
        enum: [flat, mean, sequence]
        default: mean
      n_future:
        type: integer
        minimum: 0
        default: 10
    additionalProperties: false
    default: {}
  seed:
    type: integer
    default: 0
required: [dataset]
additionalProperties: false
