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
  seed:
    type: integer
    default: 0
required: [dataset]
additionalProperties: false
